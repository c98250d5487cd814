#!/usr/bin/env bash
# Reproduce the paper's tables: collect -> label -> train -> roll out -> tables.
#   bash reproduce_all.sh [--profile smoke|cpu|paper] [--run-dir DIR] [--seeds N] [--ablation]
#                         [--from-checkpoints]
# Sets up .venv on first use, prints each command before it runs it, stops at the first failing
# stage (and names it), and skips stages whose outputs are already complete, so a rerun after an
# interruption continues where it stopped.
# --seeds N (N >= 1; default 3 for the cpu and paper profiles, 1 for smoke): with N > 1 it also
# trains and rolls out all four models of both tasks with training seeds 1..N-1 on the same data
# (DIR/seeds/seed<k>; experiments/seeds.toml through scripts/sweep.py, one job per (seed, task),
# one per core at a time, one thread each) and adds tables/seeds.*: every
# claim's verdict per seed and pooled over seeds x matched sets (and tables/starts.* each seed's
# 50 evaluation starts and their pool, tables/seed_spread.* how far the seeds spread on those starts
# and on the 50 development starts, DIR/dev_starts/); a long run (a (seed, task) job
# trains for about 50 min and rolls out for 5-12 min on one core, so about 2 h for --seeds 3 on 2
# cores) that continues across invocations.
# --from-checkpoints trains nothing: it uses the committed weights (checkpoints/*/*/weights.pt),
# checks every latents.json against them (03_train.py --check-latents) and rolls out and tabulates
# from them (about 30 min on 2 cores instead of about 75; with --seeds 3 about 70 min).
# --ablation also runs the declared experiment experiments/ablation_latent.toml (13 trainings of the
# proposed wiping models at about half the cpu budget, through scripts/sweep.py: which reading of the
# losses the latents depend on, and the training protocol; about 50 min on 2 cores) and its table
# (scripts/ablation_latent.py).
# --tune also runs the paper's weight tuning on our data: experiments/weights_grid.toml (48 short
# trainings, 10644 s of training in all here: about 90 min on 2 cores), the selection rule on the
# validation windows (scripts/weights_grid.py -> tables/weights_grid.*), and the tuned rows (experiments/tuned.toml:
# each selected setting trained at the full budget and rolled out in DIR/tuned). Without --tune, a
# run dir that has tuned rows (DIR/tuned/checkpoints/*/*/tuned.json) rolls them out again as well.
set -euo pipefail
cd "$(dirname "$0")"
profile=cpu
run_dir=""
seeds=""
ablation=0
tune=0
from_checkpoints=0
need_value() {  # an option that takes a value, given none: one line, exit 2, before anything runs
    [ $# -ge 2 ] && [ -n "$2" ] && [ "${2#--}" = "$2" ] \
        || { echo "reproduce_all: $1 needs a value" >&2; exit 2; }
}
while [ $# -gt 0 ]; do
    case "$1" in
        --profile) need_value "$@"; profile="$2"; shift 2 ;;
        --run-dir) need_value "$@"; run_dir="$2"; shift 2 ;;
        --seeds) need_value "$@"; seeds="$2"; shift 2 ;;
        --ablation) ablation=1; shift ;;
        --tune) tune=1; shift ;;
        --from-checkpoints) from_checkpoints=1; shift ;;
        -h|--help) awk 'NR > 1 && !/^#/ { exit } NR > 1' "$0"; exit 0 ;;  # the comment block above
        *) echo "reproduce_all: unknown argument $1" >&2; exit 2 ;;
    esac
done
case "$profile" in smoke|cpu|paper) ;; *) echo "reproduce_all: unknown profile $profile" >&2; exit 2 ;; esac
run_dir=${run_dir:-results/$profile}
# The committed tables and the docs' headline are pooled over 3 training seeds: by default a run
# makes what they are made of (--seeds 1 for one seed; the smoke profile checks plumbing only).
seeds=${seeds:-$([ "$profile" = smoke ] && echo 1 || echo 3)}
case "$seeds" in
    ''|*[!0-9]*|0*) echo "reproduce_all: --seeds takes a whole number of training seeds, 1 or more (got $seeds)" >&2; exit 2 ;;
esac
bash scripts/setup_venv.sh
export MUJOCO_GL=${MUJOCO_GL:-egl} PYTHONPATH=.
PY=.venv/bin/python
timings="$run_dir/timings.txt"
mkdir -p "$run_dir" 2>/dev/null || true  # an unwritable run dir is reported by the first stage
# One header line per invocation, so the stage times of a rerun (skipped stages take seconds) are
# told apart from the run that did the work.
echo "# reproduce_all $(date -u +%Y-%m-%dT%H:%M:%SZ) --profile $profile --seeds $seeds$([ "$from_checkpoints" -eq 1 ] && echo ' --from-checkpoints')" >> "$timings" 2>/dev/null || true

stage() {  # stage NAME CMD...: print, run, time, and name the stage on failure
    local name=$1; shift
    echo "+ $*"
    local t0=$SECONDS
    if ! "$@"; then
        echo "reproduce_all: stage '$name' failed (command: $*)" >&2
        exit 1
    fi
    echo "$name $((SECONDS - t0)) s" >> "$timings" 2>/dev/null || true
}

per_task() {  # per_task SCRIPT OUTPUT [ARGS]: run SCRIPT [ARGS] for each task whose OUTPUT is missing
    local script=$1 output=$2 task
    shift 2
    for task in wiping pick_and_place; do
        if [ -f "${output//TASK/$task}" ]; then
            echo "= ${script%.py} $task: done, skipped"
        else
            stage "${script%.py} $task" $PY "$script" --profile "$profile" --run-dir "$run_dir" --task "$task" "$@"
        fi
    done
}

# A task's folder or dataset appears only when complete (written under a temporary name). The
# markers are files git does not keep: a fresh clone has the committed records of results/cpu
# (meta.json, figures, rollouts.csv, logs) but not the demos, datasets, checkpoints or traces, so
# there every stage runs again (01_collect replacing the records of its folder).
per_task 01_collect.py "$run_dir/data/TASK/demos/episode_0000.npz" --overwrite
per_task 02_label.py "$run_dir/datasets/TASK.npz"
if [ "$ablation" -eq 1 ]; then  # experiments/ablation_latent.toml through submitit, then its table
    stage "ablation" $PY scripts/sweep.py ablation_latent --set run_dir="$run_dir"
    stage "ablation table" $PY scripts/ablation_latent.py --run-dir "$run_dir"
fi
# 03_train skips finished checkpoints and resumes interrupted ones; 04_rollout skips finished models.
if [ "$from_checkpoints" -eq 1 ]; then
    train_or_check=(--check-latents)
else
    train_or_check=(--resume)
fi
stage "03_train" $PY 03_train.py --profile "$profile" --run-dir "$run_dir" "${train_or_check[@]}"
stage "04_rollout" $PY 04_rollout.py --profile "$profile" --run-dir "$run_dir"
if [ "$tune" -eq 1 ]; then  # the grid through submitit, then its table and the selection
    stage "weights_grid" $PY scripts/sweep.py weights_grid --set run_dir="$run_dir"
    stage "weights_grid table" $PY scripts/weights_grid.py --run-dir "$run_dir"
fi
if [ "$tune" -eq 1 ] || compgen -G "$run_dir/tuned/checkpoints/*/*/tuned.json" > /dev/null; then
    stage "tuned" $PY scripts/sweep.py tuned --set profile="$profile" run_dir="$run_dir" \
        train_mode="${train_or_check[0]}"
    # the stated objective at the collapsed and the tuned solution (reads the trainings' logs)
    stage "objective" $PY scripts/objective.py --run-dir "$run_dir" --task wiping --model act_proposed
fi
# The ceiling (recorded demos replayed through the same loop), the closed-loop figures of the
# finger and the grasp, where the grasp fails and why (the hand and finger around the first
# closing, the arm's lag), and which latents steer (docs/STEER.md's table); they read what 01 and
# 04 wrote and take a few minutes.
if [ "$profile" != smoke ]; then
    stage "oracle" $PY scripts/oracle.py --run-dir "$run_dir"
    stage "closed_loop_figures" $PY scripts/closed_loop_figures.py --run-dir "$run_dir"
    stage "grasp_mechanism" $PY scripts/grasp_mechanism.py --run-dir "$run_dir"
    stage "steer_axes" $PY scripts/steer_axes.py --run-dir "$run_dir"
fi
extra=()
if [ "$seeds" -gt 1 ]; then
    # The declared experiment experiments/seeds.toml through submitit (scripts/sweep.py): one job
    # per (seed, task) (03_train + 04_rollout of the task's models in DIR/seeds/seed<k>, the main
    # run's data hard-linked), as many at once as there are cores; finished jobs are skipped.
    stage "seeds" $PY scripts/sweep.py seeds --set profile="$profile" run_dir="$run_dir" \
        train_mode="${train_or_check[0]}" --grid seed="$(seq -s, 1 $((seeds - 1)))"
    for ((k = 1; k < seeds; k++)); do extra+=("$run_dir/seeds/seed$k"); done
fi
stage "05_tables" $PY 05_tables.py --profile "$profile" --run-dir "$run_dir" \
    ${extra[@]+--extra-run-dirs "${extra[@]}"}
if [ "$seeds" -gt 1 ]; then
    # The same weights on the 50 development starts, a second set of starts for the spread
    # (about 17 min on 2 cores; records made with the same weights are kept, so none on the
    # committed weights), then how far the seeds spread on each set against interchangeable seeds.
    if [ "$profile" != smoke ]; then
        stage "dev_starts" $PY scripts/dev_starts.py --run-dir "$run_dir"
    fi
    stage "seed_spread" $PY scripts/seed_spread.py --run-dir "$run_dir"
    # Every lever tried on that spread, one table and figure over the studies' committed tables.
    if [ -f "$run_dir/tables/weights_arms.csv" ]; then
        stage "levers" $PY scripts/levers.py --run-dir "$run_dir"
    fi
    # Whether the host moves that spread: the committed wiping seeds retrained on another machine
    # (experiments/host_twins.toml), where its jobs' records are; it re-reads them, rolls nothing out.
    if [ -d "$run_dir/pilots/host_twins" ]; then
        stage "host_twins" $PY scripts/host_twins.py --run-dir "$run_dir"
    fi
    # Each model's trainings of the committed setting pooled until its TSR is known to +-10 points,
    # per task (experiments/wiping_pool.toml, pick_pool.toml), where those jobs' records are, and the
    # same trainings on the evaluation starts (wiping_pool_eval.toml, pick_pool_eval.toml), where
    # theirs are; it rolls nothing out.
    for pool in wiping_pool:wiping pick_pool:pick_and_place; do
        pool_task=${pool#*:} pool=${pool%:*}
        if [ -d "$run_dir/pilots/$pool" ]; then
            stage "$pool" $PY scripts/pool.py "$pool" --run-dir "$run_dir"
            if compgen -G "$run_dir/pilots/*/*/*/sweep_eval_*_${pool_task}_*.json" > /dev/null; then
                stage "${pool}_eval" $PY scripts/pool.py "${pool}_eval" --run-dir "$run_dir"
            fi
        fi
    done
fi
# Pick-and-place success under the paper's four listed failures alone, beside every table's reading
# (CHOICES "placement_success"; it re-reads the rollouts.csv files and rolls nothing out).
stage "success_readings" $PY scripts/success_readings.py --run-dir "$run_dir"
# The docs embed the cpu run's tables: keep them equal to what this run generated. They quote the
# seeds tables too, which a run with --seeds 1 does not make: then the docs are left as they are.
if [ "$run_dir" = results/cpu ] && [ -f "$run_dir/tables/seeds.csv" ]; then
    stage "sync_doc_tables" $PY scripts/sync_doc_tables.py
elif [ "$run_dir" = results/cpu ]; then
    echo "= sync_doc_tables: skipped (README and docs/ quote the 3-seed tables; this run made $seeds seed(s))"
fi
echo "reproduce_all: done; tables in $run_dir/tables, stage times in $timings"
