"""Every number taken from the paper, each with the table or section it comes from.

Oishi, Sakaino, Tsuji, "Imitation Learning Based on Disentangled Representation Learning of
Behavioral Characteristics", CoRL 2025 (`../shared/paper/paper.tex`).

A reviewer checks this file against the paper and nothing else. Where the paper is silent or
ambiguous, the choice we made is written next to the value as `Choice:` with its reason.
"""

from __future__ import annotations

# --------------------------------------------------------------------------------------------
# Robot control (Appendix "Robot Control Configuration")
# --------------------------------------------------------------------------------------------
CONTROL_PERIOD_S = 0.002  # bilateral control and autonomous position/force control run at 2 ms
DOWNSAMPLE = 20  # "downsampled every 20 steps and used for training"
LEARNING_PERIOD_S = CONTROL_PERIOD_S * DOWNSAMPLE  # 40 ms; the model is queried every 20 steps
N_JOINTS = 8  # "The CRANE-X7 has eight degrees of freedom, including the hand" (Preliminaries)
STATE_DIM = 3 * N_JOINTS  # s_t = [q_t, dq_t, tau_t] (Preliminaries, "Robot System and Data Format")

# --------------------------------------------------------------------------------------------
# Policy learning (Sections "Policy Learning", "Online Inference"; Tables of hyperparameters)
# --------------------------------------------------------------------------------------------
WINDOW = 50  # W, "Window size (=W) 50" (Tables "Hyperparameters of ACT" / "of CVAE-LSTM")
LATENT_DIM = 3  # "The latent space dimension was set to 3" (Experimental Setup)
N_CONSTRAINED = 2  # S = 2 constrained latents (Experimental Setup)
N_UNCONSTRAINED = 1  # N = 1 unconstrained latent (Experimental Setup)
WEAK_LABEL_LEVELS = (0.0, 0.5, 1.0)  # y_s in {0.0, 0.5, 1.0} (Section "Disentangled Representation ...")

# Table "Training parameters"
ADAM_BETAS = (0.9, 0.999)
LEARNING_RATE = 1.0e-3
GRAD_CLIP_NORM = 1.0
BATCH_SIZE = 256
EPOCHS = {"act": 5000, "cvae_lstm": 1000}  # "1000 (Seq2Seq), 5000 (ACT)"
# Which weights every table evaluates, an arm of common/learn/averaging.ARMS. The paper is silent;
# the arm is chosen by the rule of CHOICES["evaluated_weights"] (tables/weights_arms.md). Set to the
# chosen arm together with a regeneration of every committed checkpoint (03_train.py refuses to
# check or evaluate a weights.pt that holds other weights than this names). The rule chose "ema".
EVALUATED_ARM = "ema"
# Choice (the paper is silent): a latent dim "carries something", is open, when its KL to the prior
# exceeds this many nats on the validation windows: the one reading for the weight grid's selection
# rule, the stated objective and 03_train.py's report of latents that averaged weights open or close.
KL_OPEN = 0.1

# Table "Hyperparameters of ACT"
ACT_ENCODER_LAYERS = 2
ACT_DECODER_LAYERS = 3
ACT_HIDDEN_DIM = 48
ACT_FEEDFORWARD_DIM = 192
ACT_HEADS = 4
# Choice: ACT's dropout is not given in the paper; the original ACT uses 0.1.
ACT_DROPOUT = 0.1

# Table "Hyperparameters of CVAE-LSTM"
LSTM_ENCODER_LAYERS = 3
LSTM_DECODER_LAYERS = 3
LSTM_OUTPUT_FC_LAYERS = 1
LSTM_HIDDEN_DIM = 256

# Table "Hyperparameters of the weak-label predictor": 1 -> 3 -> 3 -> 1, ReLU
LABEL_MLP_INPUT = 1
LABEL_MLP_HIDDEN = (3, 3)
LABEL_MLP_OUTPUT = 1

# What the weak-label MLPs read in training. The paper: "The latent variable z is then sampled from
# this distribution, and the decoder learns to reconstruct A_t from this sampled z" (Policy
# Learning) and "Each constrained latent variable z_s^c is fed into a multi-layer perceptron"
# (Disentangled Representation Learning): the sample. "mu" (the posterior mean) is the reading
# this repository used first; it stays selectable for the ablation (tables/ablation_latent.md).
LABEL_INPUTS = ("sample", "mu")
LABEL_INPUT = "sample"
# eq. (L_rec) L_rec = (1/W) sum_j (s_{t+j} - s_hat_{t+j})^2: the square of a state *vector* reads as
# its squared norm, a sum over the 24 state dims ("sum"); "the mean squared error of the predicted
# state vectors" can also be read as a mean over them ("mean", 24x smaller, which shifts the
# balance alpha/beta/gamma were set for). Choice: decided by the ablation, see CHOICES.
REC_REDUCTIONS = ("mean", "sum")
REC_REDUCTION = "mean"
# What the decoders emit: the states of A_t themselves ("absolute": "the decoder learns to
# reconstruct A_t") or an offset from the conditioning state s_t ("offset", A_hat = s_t + f).
# Choice: see CHOICES["decoder_output"].
DECODER_OUTPUTS = ("offset", "absolute")
DECODER_OUTPUT = "offset"
# What A_t holds, the sequence the decoder predicts from the follower's s_t: the follower's own
# states ("follower": Section "Policy Learning", A_t = [s_t .. s_{t+W-1}] of the robot's states) or
# the leader's over the same steps as the follower's command [q_l, dq_l, -tau_l] ("leader": the
# reading of bilateral-control imitation learning, the authors' earlier work and Bi-ACT). A pilot
# variant only (issue 34 item 6), never a headline: CHOICES["target"].
TARGETS = ("follower", "leader")
TARGET = "follower"

# Table "Loss function weights (alpha, beta, gamma) used in each task and model".
# gamma is "--" for the baselines ("For baseline models ... gamma was not applied"): None here.
LOSS_WEIGHTS = {
    "wiping": {
        "act": (1.0, 4.0, None),
        "act_proposed": (1.0, 1.0, 0.5),
        "cvae_lstm": (1.0, 4.0, None),
        "cvae_lstm_proposed": (1.0, 0.3, 2.5),
    },
    "pick_and_place": {
        "act": (1.0, 4.0, None),
        "act_proposed": (1.0, 2.0, 5.0),
        "cvae_lstm": (1.0, 4.0, None),
        "cvae_lstm_proposed": (1.0, 0.3, 2.5),
    },
}

MODELS = ("act", "act_proposed", "cvae_lstm", "cvae_lstm_proposed")
MODEL_LABELS = {  # row names used in the paper's tables
    "cvae_lstm": "CVAE-LSTM",
    "cvae_lstm_proposed": "CVAE-LSTM (Proposed)",
    "act": "ACT",
    "act_proposed": "ACT (Proposed)",
}
TASKS = ("wiping", "pick_and_place")

# Directive columns per task, in latent order z1, z2 (Experimental Setup: wiping z1 <-> physical,
# z2 <-> temporal). Choice: the paper does not say which latent carries which pick-and-place
# directive; we take z1 <-> temporal, z2 <-> spatial, the order of its Table "Pick-and-Place".
DIRECTIVES = {"wiping": ("physical", "temporal"), "pick_and_place": ("temporal", "spatial")}
# The results tables' layout: rows in the paper's order, latent axes z1..z3, and the directive
# columns temporal first (the paper's "temp | phys" and "temp | spat").
TABLE_ROW_ORDER = ("cvae_lstm", "cvae_lstm_proposed", "act", "act_proposed")
PROPOSED_MODELS = ("cvae_lstm_proposed", "act_proposed")
BASELINE_OF = {"cvae_lstm_proposed": "cvae_lstm", "act_proposed": "act"}
LATENT_AXES = (1, 2, 3)
DIRECTIVE_ABBREV = {"temporal": "temp", "physical": "phys", "spatial": "spat"}


def table_directives(task: str) -> tuple[str, ...]:
    """A task's directive columns in the paper's table order (temporal first)."""
    return ("temporal",) + tuple(d for d in DIRECTIVES[task] if d != "temporal")


# Table "Correspondence ... modifier directive and weakly supervised labels" (plus Limitation for
# pick-and-place): names of the levels 0.0 / 0.5 / 1.0.
LEVEL_NAMES = {
    "physical": ("weak", "moderate", "strong"),
    "temporal": ("slow", "moderate", "fast"),
    "spatial": ("left", "center", "right"),
}

# --------------------------------------------------------------------------------------------
# Online inference (Section "Online Inference", eq. (WAC))
# --------------------------------------------------------------------------------------------
# Choice: i is the *age* of a prediction (i = 1 is the newest chunk, A_{t}[1]), as eq. (WAC) is
# written. "No weight" = no averaging: the newest chunk's next step alone. exp(-m i): the paper
# gives no m; the original ACT uses m = 0.01 (with oldest-first indexing); we keep newest-first
# indexing (the paper's i) and m = 0.01 as default.
WEIGHTINGS = ("none", "inv", "exp", "invlog")  # No weight, 1/(i+1), exp(-m i), 1/log(i+1)
WEIGHTING_LABELS = {
    "none": "No weight",
    "inv": "w_i=1/(i+1)",
    "exp": "w_i=exp(-m*i)",
    "invlog": "w_i=1/log(i+1)",
}
DEFAULT_WEIGHTING = "invlog"  # eq. (WAC) uses w_i = 1/log(i+1)
EXP_WEIGHT_M = 0.01

# z_cmd grid (Results): each varied coordinate takes +-1, +-2 (and 0 in the neutral setting).
Z_LEVELS = (-2.0, -1.0, 0.0, 1.0, 2.0)
# Proposed: vary z1^c or z2^c only (9 settings); baselines: vary each of z1, z2, z3 (13 settings).
GRID_AXES = {"proposed": (0, 1), "baseline": (0, 1, 2)}
# Action-chunking table: 5 trials per (model, weighting), z_cmd changed online (docs/DESIGN.md).
CHUNKING_TRIALS = 5

# --------------------------------------------------------------------------------------------
# Metrics (Appendix "Evaluation Metrics Details")
# --------------------------------------------------------------------------------------------
REFERENCE_TRIALS_PER_LEVEL = 4  # "For each level, four trials were conducted"
WIPING_CYCLES = 3  # temporal feature: time to complete three wiping cycles; physical: 3-cycle mean
MDE_BOLD_BELOW = 0.50  # "Latent variables with a compatibility score below 0.50 are highlighted"
MDE_MIN_POINTS = 3  # Choice: fewer than 3 rollouts with a feature gives "--" (no line can be judged)

# Tables "Reference line parameters (a, b)" for both tasks: y = a x + b.
REFERENCE_LINES = {
    ("wiping", "temporal"): (-6.379, 12.414),  # seconds for three cycles
    ("wiping", "physical"): (-1.115, -1.017),  # N m, per-cycle minimum of tau4
    ("pick_and_place", "temporal"): (-7.097, 16.525),  # seconds, motion start to placing
    # rad, "final joint angle q2 of joint 2"; the values look like raw servo angles (offset by pi):
    # compare slopes, not absolute values (docs/DESIGN.md).
    ("pick_and_place", "spatial"): (-0.725, 3.526),
}

# --------------------------------------------------------------------------------------------
# The paper's reported results, diffed against ours by 05_tables.py. None = "--" in the paper.
# --------------------------------------------------------------------------------------------
# Table "Success rate and modifier directive conformity index in the Wiping task":
# TSR (successes, trials) and MDE[(axis, directive)].
PAPER_WIPING = {
    "cvae_lstm": {
        "tsr": (13, 13),
        "mde": {(1, "temporal"): 1.09, (1, "physical"): 1.01, (2, "temporal"): 1.06,
                (2, "physical"): 1.04, (3, "temporal"): 1.11, (3, "physical"): 0.92},
    },
    "cvae_lstm_proposed": {
        "tsr": (9, 9),
        "mde": {(1, "temporal"): 0.69, (1, "physical"): 0.63, (2, "temporal"): 0.22,
                (2, "physical"): 0.63, (3, "temporal"): None, (3, "physical"): None},
    },
    "act": {
        "tsr": (0, 13),
        "mde": {(a, d): None for a in (1, 2, 3) for d in ("temporal", "physical")},
    },
    "act_proposed": {
        "tsr": (8, 9),
        "mde": {(1, "temporal"): 0.43, (1, "physical"): 1.47, (2, "temporal"): 1.00,
                (2, "physical"): 1.95, (3, "temporal"): None, (3, "physical"): None},
    },
}

# Table "Success rate and modifier directive conformity index in the Pick-and-Place task".
PAPER_PICK_AND_PLACE = {
    "cvae_lstm": {
        "tsr": (13, 13),
        "mde": {(1, "temporal"): 1.05, (1, "spatial"): 0.05, (2, "temporal"): 1.02,
                (2, "spatial"): 0.67, (3, "temporal"): 1.01, (3, "spatial"): 1.38},
    },
    "cvae_lstm_proposed": {
        "tsr": (9, 9),
        "mde": {(1, "temporal"): 1.09, (1, "spatial"): 1.04, (2, "temporal"): 1.35,
                (2, "spatial"): 2.06, (3, "temporal"): None, (3, "spatial"): None},
    },
    "act": {
        "tsr": (13, 13),
        "mde": {(1, "temporal"): 1.00, (1, "spatial"): 1.04, (2, "temporal"): 1.05,
                (2, "spatial"): 1.00, (3, "temporal"): 0.98, (3, "spatial"): 1.04},
    },
    "act_proposed": {
        "tsr": (9, 9),
        "mde": {(1, "temporal"): 1.24, (1, "spatial"): 0.97, (2, "temporal"): 1.00,
                (2, "spatial"): 1.00, (3, "temporal"): None, (3, "spatial"): None},
    },
}

# Table "Relationship between weight parameters and task success rate (TSR) in action chunking"
# (wiping, proposed models only): (successes, trials) per weighting.
PAPER_RESULTS = {"wiping": PAPER_WIPING, "pick_and_place": PAPER_PICK_AND_PLACE}

PAPER_CHUNKING = {
    "cvae_lstm_proposed": {"none": (0, 5), "inv": (5, 5), "exp": (0, 5), "invlog": (5, 5)},
    "act_proposed": {"none": (0, 5), "inv": (0, 5), "exp": (5, 5), "invlog": (5, 5)},
}

# --------------------------------------------------------------------------------------------
# Choices made where the paper is silent (each also commented where it is implemented)
# --------------------------------------------------------------------------------------------
CHOICES = {
    "weak_labels": "y_s of a window = the operator's declared level at the window's first step "
                   "(02_label.py); the paper's demonstrator annotates intent, not measured features.",
    "label_mlp_input": "in training each weak-label MLP reads the sampled z^c_s (the paper's text, "
                       "LABEL_INPUT); in evaluation z = mu. Reading mu instead is selectable "
                       "(--label-input mu) and measured in tables/ablation_latent.md.",
    "loss_reductions": "L_rec = (1/W) sum_j of the per-step squared error, mean over the batch, with "
                       "the state dims reduced by REC_REDUCTION; L_kl = sum over latent dims, mean "
                       "over batch; L_modi = sum over the 2 constrained latents of each one's "
                       "batch-mean BCE-with-logits (common/learn/models.py).",
    "rec_reduction": "mean over the 24 state dims. Eq. (L_rec) can be read either way; the ablation "
                     "(tables/ablation_latent.md, heads on the sample, same budget) decides: for "
                     "CVAE-LSTM (Proposed) the mean gives val L_modi 0.62 against 0.86 and "
                     "Spearman z2<->temporal 0.92 against 0.79 at the same per-dim L_rec (0.164 / "
                     "0.158); for ACT (Proposed) both readings collapse the posterior (KL ~ 0). "
                     "The text's 'mean squared error' also reads as a mean.",
    "cpu_protocol": "the cpu profile trains at batch 64 with the CVAE-LSTM's hidden size 128 (paper: "
                    "256, batch 256; depth, W, latent and heads unchanged). At equal wall time "
                    "(tables/ablation_latent.md, protocol rows) the paper's size and batch give 92 "
                    "LSTM steps with val L_rec 0.454 and L_modi at chance (1.35); batch 64 gives "
                    "0.164 / 0.62, batch 32 0.158 / 0.65, hidden 64 0.143 / 0.72 with the temporal "
                    "label leaking into z3; grid rollouts 6, 9, 9, 8 of 9. ACT (width unchanged): "
                    "batch 64 L_rec 0.169 against 0.215 at batch 256 and 0.178 at batch 32. 03_train.py CPU_*. "
                    "At equal steps in closed loop, declared before its jobs (experiments/demos_seeds.toml "
                    "cases person_hidden256 and person_batch256, CVAE-LSTM, 3200 steps, seeds 0-2, the 50 "
                    "development starts; descriptive, read by 'at least 5 more of the 150 successes and "
                    "the seeds within 20 points'): hidden 256 succeeds 12 / 11 / 9 and batch 256 7 / 10 "
                    "/ 10, against 14 / 12 / 4 as profiled; neither reading holds (32 and 27 of 150, 35 "
                    "needed), though both bring the seeds within 6 points. Hidden 256 misses the block "
                    "62 times of 150 against 116 and sets it between the areas 48 times against 1 "
                    "(tables/success_readings.md). The profile stays: batch 256 takes 4x the samples, "
                    "and hidden 256 took about 1.0-1.4 s a step with another job beside it (0.6 s "
                    "alone), against hidden 128's 0.17 s.",
    "decoder_output": "both decoders predict A_t as an offset from s_t (A_hat = s_t + f; A_t starts at "
                      "s_t). Predicting the states themselves ('absolute', selectable) did not help "
                      "the closed loop: a CVAE-LSTM (Proposed) pilot on pick-and-place (1600 steps) "
                      "missed the block in 9/9 grid settings either way (README).",
    "target": "the decoder predicts the follower's own next states (the paper: A_t = [s_t .. "
              "s_{t+W-1}], 'the robot's states'), and 04_rollout commands them to the follower's "
              "position/force controller. Bilateral-control imitation learning (the authors' earlier "
              "work, Sasagawa, Sakaino, Tsuji et al.; and Bi-ACT, which builds on it) predicts the "
              "leader's next states instead, the command the "
              "4-channel law gave the follower in the demo. That reading is selectable (03_train.py "
              "--target leader) and measured as a labelled pilot variant (experiments/demos_seeds.toml "
              "case person_leader_target, 3 seeds, development starts; docs/GRASP.md 'Where the grasp still "
              "fails'); it never feeds a headline table.",
    "lstm_conditioning": "[z, s_t] sets the initial (h, c) of every decoder LSTM layer through a "
                         "linear map and is also the input at every step (non-autoregressive).",
    "act_layers": "'Encoder layers = 2' is used for both the CVAE encoder and the policy encoder; "
                  "all 3 decoder layers are used (the original ACT code returns only the first).",
    "mde_points": "MDE lines are fitted to successful grid rollouts only; for latent axis k the points "
                  "are the rollouts with z_j = 0 for j != k, so the all-zero setting belongs to every "
                  "axis; fewer than MDE_MIN_POINTS points, or a single z value, gives '--'.",
    "mde_reference": "MDE is measured against this run's reference lines (its own reference trials), "
                     "not the paper's REFERENCE_LINES, which are compared with ours separately.",
    "mde_orientation": "every table gives the raw MDE first (the paper's formula: z as commanded, "
                       "x = (z + 2) / 4). An oriented variant stands beside it, labelled, under one "
                       "rule for all four models decided on training-side data only: for each (latent "
                       "axis k, directive d) the sign of the Spearman between mu_k and d's weak labels "
                       "on the validation windows (latents.json per_dim, written for every model); "
                       "where it is negative x = 1 - x. Never decided from rollouts. (Before: only the "
                       "proposed models were mirrored, by their heads; the README quoted that value.) "
                       "Where the latent carries no information the sign is noise, so the axis is "
                       "left raw and marked 'undetermined': |Spearman| below the two-sided 5% "
                       "critical value of a rank correlation over the 1024 validation windows "
                       "(1.96 / sqrt(1023) = 0.061; the windows overlap, so the true bar would be "
                       "higher: this one only catches a sign that not even a lenient test tells "
                       "from 0), or KL per dim below 0.0019 nats, the information -1/2 log(1 - "
                       "rho^2) of a Gaussian pair at that correlation (the KL bounds the information "
                       "z_k carries about its window, hence about the label: a dim below it cannot "
                       "carry that correlation in any usable amount). Both fixed from these "
                       "reasons before the tables were read (common/evaluate/results.py ORIENT_MIN_*).",
    "matched_starts": "every z_cmd setting of a model's grid starts from the same initial conditions "
                      "(object offset, start pose: common/evaluate/rollout.py grid_specs), so z_cmd is the "
                      "only difference; matched set 0 (one rollout per setting) is the paper's "
                      "protocol, and the grid runs over INIT_SETS = 8 sets, shared by all models.",
    "intervals": "the paper gives points. Here a grid cell (TSR or MDE) has its set-0 value, its "
                 "value pooled over the 8 matched sets (one line through all their points), and a "
                 "95% percentile bootstrap of the pooled value over sets (2000 resamples, one "
                 "resample matrix per task shared by all models, so comparisons are paired); the "
                 "set, not the rollout, is resampled because a collapsed latent makes one set's "
                 "settings near-copies. TSRs of independent trials (starts, chunking) carry Wilson "
                 "95% intervals (common/evaluate/metrics.py). Over training seeds (tables/seeds.*), "
                 "every run's matched sets are clusters of their own and the bootstrap resamples "
                 "the seeds x sets clusters together (3 x 8 = 24), as the issue asks: this treats a "
                 "seed's sets as exchangeable with another seed's, so it understates the variance "
                 "between seeds when they differ; the per-seed verdicts beside it show that. The "
                 "oriented MDE mirrors each run's sets by that run's own latents; chunking trials of "
                 "every run pool into one Wilson interval.",
    "undefined_resamples": "a bootstrap resample in which a cell is undefined (an MDE with fewer "
                           "than MDE_MIN_POINTS points or one z) is counted at whichever end of "
                           "the 95% interval is worse: the lower end is the 2.5% quantile with "
                           "the undefined resamples at -inf, the upper the 97.5% one with them at "
                           "+inf; the share of defined resamples is reported beside the cell. An "
                           "interval over the defined resamples alone is conditioned on the cell "
                           "being defined and comes out implausibly tight; resampling so that the "
                           "cell stays defined conditions the same way. Counting them at the "
                           "worse end needs no threshold: with up to 2.5% undefined the interval "
                           "only widens, beyond that an end is unbounded and the verdict "
                           "inconclusive (common/evaluate/metrics.py percentile_interval).",
    "verdicts": "a claim is judged on the pooled values: 'reproduced' when the 95% interval of every "
                "condition's margin lies on the claim's side of its threshold (comparisons of two "
                "grid cells use the paired bootstrap of their difference), 'not reproduced' when one "
                "lies wholly on the other side, 'inconclusive' when an interval straddles it, 'not "
                "evaluable' when a cell is missing. An equality with 0% or 100% is reproduced when "
                "the interval contains it (an unbounded interval: inconclusive). Raw and oriented "
                "verdicts are both given, raw first; a point verdict on set 0 alone (the paper's "
                "protocol) is kept beside them, '—' for the chunking claims, whose trials are "
                "independent starts with no matched set 0.",
    "object_offset": "the eraser / block starts up to +-1 cm (common/sim/scripted_operator.py OBJECT_OFFSET_M) "
                     "from its nominal place along x and y, in demos and rollouts, as when a person "
                     "puts it down; the paper does not say. The rollouts repeat matched set 0 at "
                     "zero offset (tables/offset_cost.md) to show what the unseen offset costs.",
    "grasp_model": "the fingers do not collide; what the closing jaws take follows the CRANE-X7 "
                   "hand's published geometry (common/sim/robot.py Grasp: the swept jaw region, "
                   "centring, a closed hand takes nothing, opening releases), with the finger "
                   "length and width derived from the published inertia.",
    "placement_success": "the paper's pick-and-place success is 'grasping the object from the initial "
                         "pose and placing it onto the designated workspace'; its failure cases "
                         "'included missing the object during grasping, unintended gripper actuation "
                         "mid-air, failure to open the gripper during placement, or unintentional "
                         "stopping', and TSR is judged 'regardless of whether the generated motion "
                         "reflects the intended modifier directive'. Here the block must end inside "
                         "one of the three placement areas, any of them whatever z_cmd asked for "
                         "(common/sim/tasks.py placement_area: squares of half-width "
                         "robot.PLACE_AREA_HALF = 45 mm around robot.place_xy, the three marked "
                         "places of the paper's Fig. (B)); a block set down elsewhere fails as 'block "
                         "not placed in an area', a case the paper's list does not name. That reading "
                         "was fixed when the task was built, before any result, and every table uses "
                         "it. The other reading, that the four listed cases are the only failures, "
                         "is reported beside it and never in its place (scripts/success_readings.py, "
                         "tables/success_readings.md: the same check without its area test). It was "
                         "examined only after ACT's between-areas placements were found "
                         "(docs/GRASP.md), so no choice rests on it. Measured: on the 50 evaluation "
                         "starts ACT's three seeds go from 88 / 78 / 62% to 88 / 96 / 76% under it, ACT "
                         "(Proposed)'s from 24 / 36 / 42% to 52 / 50 / 98%, the CVAE-LSTMs' by at most 2 "
                         "points (they miss the block); ACT at the paper's protocol (six seeds, "
                         "development starts) from 54-90% to 88-98%.",
    "no_weight": "'No weight' = one-hot weights (1, 0, ...): the newest chunk's next step alone, "
                 "through the same eq. (WAC) code path as the other schemes.",
    "spatial_joint": "'joint 2' of the paper is read as Dynamixel ID 2 = the base joint q1, and its "
                     "angles as raw servo angles q1 + pi (common/sim/tasks.py SPATIAL_OFFSET_RAD).",
    "online_switch_trials": "10 action-chunking trials per (model, weighting) (paper: 5) grasp under "
                            "their first directive and switch z_cmd 5 s after the grasp, once wiping "
                            "is under way (and back 13 s after it in the neutral->fast+strong trials): "
                            "slow->fast, fast->slow, weak->strong, strong->weak, neutral->fast+strong->"
                            "neutral, each twice (common/evaluate/rollout.py); trial k starts from the same "
                            "initial conditions under every weighting, and runs again with z_cmd held "
                            "(the no-switch control). The command's oscillation is the RMS of the "
                            "second difference of the commanded arm joint angles. 'Followed' is "
                            "judged on the paired difference switched - control per trial (the "
                            "control shares the start and everything before the switch), its mean "
                            "with a bootstrap 95% interval over the trials; each window's "
                            "half-cycles come from that window's samples alone. Beside the "
                            "paper's TSR, the TSR over the trials that reached the switch "
                            "(Wilson 95%): failures before it are failed grasps, which the "
                            "weighting does not address.",
    "demos_per_combination": "4 demonstrations per 3x3 level combination (01_collect.py "
                             "DEMOS_PER_COMBINATION; --demos-per-combination N for more); the paper "
                             "does not give its count. Measured with a person's habits (ACT, "
                             "pick-and-place, 50 starts, the same 3200 steps): N = 8 gave 27/50, "
                             "N = 4 gave 34/50 and 21/50 with another training seed, so twice the "
                             "demos at the cpu budget show no gain beyond what a seed does; N stays "
                             "at the 4 it was before the measurement. That measurement is one "
                             "training's last iterate each, inside the noise issue 34 measured "
                             "(a seed or a neighbouring checkpoint moves that TSR by tens of "
                             "points). "
                             "Third lever on the seed spread, its rule fixed with its candidates "
                             "before any of its pilots ran (2026-12-18, 18:25 UTC; "
                             "experiments/demos_seeds.toml case person_demos8, "
                             "scripts/demos_seeds.py): in all six trainings of the step-budget "
                             "pilot the validation L_rec is lowest at 20-40% of the budget and "
                             "rises after it (tables/budget_arms_val.csv), so the trainings fit "
                             "the 36 demos' own particulars, and each seed may fit others; more "
                             "demos is the usual remedy. "
                             "N4 = 4 demos per combination (36, the committed data); N8 = 8 (72), "
                             "the same operator and habits (the person case), at the same cpu "
                             "budget of 3200 steps (so half the epochs), the EMA weights. "
                             "Rule: ACT and CVAE-LSTM on pick-and-place, training seeds 0, 1 and 2, "
                             "the 50 development starts, successes pooled over the 6 trainings "
                             "(300 rollouts); the step budget's test: N8 is adopted only if (a) it "
                             "has at least 10 more successes than N4 and (b) for neither model "
                             "does the range of its three seeds' successes grow by more than 5; "
                             "otherwise N4 stays (the cheaper). Adopting N8 means collecting "
                             "again and regenerating every table. "
                             "Its second arm, fixed with it before any of its results were seen "
                             "(2026-12-18, 18:29 UTC; case person_demos8_6400): the paper sets its "
                             "budget in epochs, so twice the demos at the paper's protocol means "
                             "twice the steps; N8E = N8's trainings continued to 6400 steps (the "
                             "EMA's time constant kept at 320; the same epochs over 72 demos as "
                             "N4's 3200 steps over 36), tested against N4 by the same (a)/(b) test. "
                             "Adopting N8E means 72 demos and 6400 steps for every model. "
                             "Outcome (pilots of 2026-12-18, tables/demos_seeds.md): N8 107 "
                             "against 143 successes of 300, (a) and (b) not met (ACT's seed range "
                             "11 -> 29: 46/25/17; CVAE-LSTM's 10 -> 3 at 6/5/8); N8E 123 against "
                             "143, (a) and (b) not met (ACT 11 -> 18: 31/20/38; CVAE-LSTM 10 -> 11). "
                             "N4 stays: twice the demos, at the same steps or the same epochs, "
                             "neither raises the development-start TSR nor brings the seeds "
                             "together.",
    "operator_habits": "the paper's demonstrations come from a person at the leader; the scripted "
                       "operator is cleaner than a person (it closes the hand the instant the "
                       "descent ends, never corrects, and varies only its overall timing, amplitude "
                       "and force). common/sim/scripted_operator.py Habits adds what a person does, "
                       "each a flag of 01_collect.py, on by default; results/cpu was regenerated on "
                       "them (commit 62752e6). The values (PERSON_HABITS), fixed from what a person does before "
                       "any pilot ran, not from rollouts: "
                       "a settle of 0.2-0.6 s with the hand at rest over the object before the "
                       "finger closes and before it opens (a visual confirmation, at least a "
                       "reaction time of about 0.2 s); corrective noise on the hand's target, an "
                       "Ornstein-Uhlenbeck offset with std 1 cm per axis and correlation time "
                       "0.5 s (the lateral deviation of a person's unconstrained reach, a few "
                       "percent of a 25 cm path, over a movement time), which the operator's arm "
                       "spring corrects and which fades linearly to zero over 1 s before contact "
                       "(grasping, placing, the whole of wiping) so grasps and placements stay "
                       "clean, while the recorded follower states, the training targets, contain "
                       "the deviations and their recoveries (DART, Laskey et al. 2017, with the "
                       "recovery in the data rather than in the labels); phase durations with their "
                       "own log-normal factor, std 0.15, sharing the time the temporal level sets "
                       "(so the temporal labels keep their meaning); and a hesitation of 0.2-0.6 s "
                       "with probability 0.25 before the reach and before the carry. "
                       "experiments/demos_ablation.toml measures each (tables/ablation_demos): on "
                       "ACT pick-and-place over 50 starts, the three together took the task from 1/50 "
                       "(clean operator) to 34/50 (21/50 with another training seed), and leaving out "
                       "any one of them, or adding them one at a time, stayed at 0-4/50: no single "
                       "habit carries it. Adopted for that reason and because a person shows them; "
                       "the values were not changed after the pilots. Those pilots were single trainings' last "
                       "iterates; repeated over 3 training seeds on the EMA weights and the "
                       "development starts (experiments/demos_seeds.toml, tables/demos_seeds), "
                       "a person's habits against the clean operator hold for ACT (+61 points, "
                       "every seed positive, the interval over seeds excluding 0); for CVAE-LSTM "
                       "the contrast is not supported either way (+13 points, one seed of three "
                       "negative). Leaving one habit out lowered ACT in 8 of 9 (habit, seed) pairs "
                       "(the settle +26, the noise +47, the phases' durations +29 points on "
                       "average) but no such contrast excludes 0 over three seeds, and without one "
                       "habit ACT reached 2-43 of 50, not the single-seed study's 0-4: each habit "
                       "helps on average, none is shown to be needed alone. The habits stay as "
                       "they were fixed.",
    "person_operator": "the paper's demonstrator holds the leader arm; here a person drives it from "
                       "the keyboard (scripts/demonstrate.py, common/sim/person_operator.py). Keys move "
                       "a hand target, and the scripted operator's own arm (Operator, HandGains: the "
                       "400 N/m spring on the grasp point, the hand kept pointing down, the weak posture "
                       "spring, the grip law) pulls the leader to it, so a person's demo and a scripted "
                       "one differ only in where the target goes. The target moves at 0.1 m/s along "
                       "each axis while a key is held, between the script's speeds at the fast level "
                       "(its carry about 0.05 m/s, its wiping 0.18 m/s on average); F8/F9 halve or "
                       "double it (the key-script wiping demo uses 0.2). One key press counts as 0.2 s held (2 cm), "
                       "because the passive viewer reports presses only, not holds or repeats. There is "
                       "no press key: to press, the person moves the target below the surface and the "
                       "spring's stretch is the force (3 cm: 12 N, the script's strong 12.7 N), which is "
                       "how the arm presses the leader in the script too. The target stays in a box in "
                       "front of the base, at most 3 cm under the table. The wrist key turns joint 7's "
                       "posture-spring target (1 rad/s; neither task needs it, the script never turns "
                       "the wrist). Each reset draws the start as a scripted demo does (Variation.draw: "
                       "the pose and object offsets) from [seed, 3, k]. The viewer's mouse force is "
                       "kept on the leader's bodies only (the person holds only the leader), and while "
                       "it moves the leader the target follows the hand so the spring does not pull it "
                       "back. Labels are what the person declares, per sample, as the script's are.",
    "velocity_limit": "the maker's limit, 4.8171 rad/s on every joint (robot.MAX_JOINT_SPEED), is not "
                      "enforced: no controller or constraint clips the speed. Measured in demos (one "
                      "per level, both tasks, the finger at its 0.8 N m): the arm joints reach at "
                      "most 1.0 rad/s on pick-and-place and 1.7 on wiping (1.44 on pick-and-place "
                      "with the person's habits), a third of the limit or less, so it never binds on "
                      "the arm. The finger reaches 13 rad/s: the operator steps its grip target from "
                      "open to closed and the finger snaps shut, which a servo limited to 4.8 rad/s "
                      "could not do. Left as a known difference (it does not depend on the friction: "
                      "13.8 rad/s at 0.1 N m, 13.2 at 0.8).",
    "finger_latch": "a deviation from the paper, measured as an option and not adopted: 04_rollout.py "
                    "--finger latch commands the finger fully open or fully closed, switching only "
                    "once the predicted finger angle has travelled two thirds of the way from one "
                    "state to the other (close below 0.367 rad, open above 0.683 rad; open 1.0, "
                    "closed 0.05), the same for all four models. The thresholds follow from that "
                    "rule alone, fixed before any latched rollout. Measured (tables/ablation_demos, "
                    "50 starts each): on pick-and-place it fails every start of every pilot, as the "
                    "ensembled finger command after a grasp never climbs back past 0.683 rad, so the "
                    "hand holds the block and never lets go ('gripper did not open (stopped)'), "
                    "while it does take the block more often; on wiping, where the hand never "
                    "opens, it raised the ACT baseline from 27/50 to 44/50. Decided: the finger stays "
                    "as predicted, for every model (the paper's way); the latch is kept as an option, "
                    "and its thresholds are not re-tuned on rollouts.",
    "act_proposed_collapse": "at the paper's wiping weights (alpha, beta, gamma) = (1, 1, 0.5) a "
                             "collapsed posterior is the optimum of the stated objective on our "
                             "data, not a defect: the weak-label loss can gain at most the "
                             "information z carries about the label, which is at most the KL it "
                             "costs (Delta L_modi <= I(y; z) <= KL, in nats), so with gamma < beta "
                             "the labels cannot pay for an open latent and only L_rec could; here "
                             "an open latent lowers val L_rec by hundredths per nat. The headline "
                             "run keeps the paper's weights; experiments/weights_grid.toml runs "
                             "the paper's own procedure ('empirically tuned individually for each "
                             "task', Limitations) on our data, with a selection rule on "
                             "validation windows only (scripts/weights_grid.py).",
    "independent_starts": "besides the grid, each model and task runs 50 independent starts at "
                          "neutral z (LeRobot's default evaluation size), tables/starts.csv.",
    "horizon": "rollouts last up to 30 s, so that a setting slower than the slow demos can still "
               "finish three wiping cycles; a wiping grid rollout ends 1 s after its third cycle, a "
               "pick-and-place one 1.5 s after the release; a motion that stops is a stall "
               "('stopped before three wiping cycles'), one that is merely slow runs out of horizon.",
    "command_hold": "the ensembled command s_{t+1} is held for the 20 control steps until the next "
                    "model query ('command values ... updated every 20 steps', Appendix).",
    "eval_numerics": "the paper does not say in what precision its policies run. Here they train "
                     "in float32, and at evaluation the decoder runs in float64 "
                     "(common/learn/models.py EVAL_DTYPE) and the ensembled command goes to the "
                     "controller on a 1e-5 grid of raw units (common/evaluate/rollout.py "
                     "COMMAND_QUANTUM; the Dynamixels resolve 1.5e-3 rad). Reason: in float32 "
                     "another CPU's kernels change ACT's outputs by about 1e-6, and a closed loop "
                     "amplifies that: the committed weights, evaluated on a second host, changed "
                     "1538 of ACT's 2000 rollouts and 2 outcomes (the CVAE-LSTM's were the same "
                     "bits). In float64 the change is about 1e-15, the grid rounds it to the same "
                     "command, and what follows the decoder (numpy, MuJoCo) computes the same on "
                     "either host (both with AVX-512; on an AVX2-only CPU the vector kernels of "
                     "numpy's tanh, the friction model, and of OpenBLAS's matrix products, the "
                     "controller's step, move the simulation's last bits, the demos' and wiping's "
                     "features and MDEs with them, and no outcome: tables/other_cpu*.csv, "
                     "tables/host_kernels.md; glibc's libm, which numpy's sin, cos, exp and arctan2 "
                     "call there, runs its FMA code on both). Measured on one host under torch's scalar and AVX2 / AVX-512 "
                     "kernels (ATEN_CPU_CAPABILITY): ACT's 50 development starts of both tasks, and "
                     "then all 1392 rollouts of the main run, the same bits, where float32 moved up "
                     "to 1.5% of a feature (tests/evaluate/test_numerics.py). The change itself "
                     "flipped 157 of the 4231 outcomes against the float32 tables, no verdict. "
                     "Cost: rollouts take about 40% longer. "
                     "The pilots committed before this change were evaluated in float32.",
    "finger_friction": "the gripper joint's friction is the maker's 0.8 N m (crane_x7_description; "
                       "common/sim/robot.py FINGER_FRICTION), in the MJCF and in the controller's friction "
                       "model; it was 0.1 (FINGER_FRICTION / 8, unexplained). Mechanism of the old "
                       "failure: MuJoCo's frictionloss is a soft constraint, a 2.39 N m s/rad damper "
                       "below 0.33 rad/s on the finger's small inertia, while the RFOB's model "
                       "F tanh(dq / 0.02) saturates at ~0.04 rad/s; the 4-channel force channel adds "
                       "the model's friction back to both motors, so at slow speeds the pair was "
                       "over-compensated (net negative damping, up to ~0.7 N m per arm at 0.8 N m). At "
                       "0.1 N m that made a stick-slip cycle of +-0.031 rad (dq8 RMS 0.12 rad/s) around "
                       "every held grip; at 0.8 N m the finger ran to its limits against the operator's "
                       "2 N m/rad grip (9 demos per task: 0/9 and 0/9, reference 0/24 and 0/24). Fix, as "
                       "a real servo's friction would be identified: the finger's model velocity is set "
                       "from a creep test of the plant (common/sim/bilateral.py FINGER_FRICTION_VEL = 0.35 "
                       "rad/s, slope 2.29 = 96% of the plant's, so the model never exceeds the plant's "
                       "friction; arm joints keep 0.02). Measured, 9 demos per task (one per level "
                       "combination, seeds [0, 0, 4k]): demos 9/9 and 9/9, reference trials 24/24 and "
                       "24/24, oracle on those demos 9/9 from the demo's start and 9/9 nominal on both "
                       "tasks; finger from 1 s after each grip change: max |q8 - target| 0.008 / 0.037 "
                       "rad (wiping / pick-and-place, there the tail of the operator's opening "
                       "overshoot), dq8 RMS 0.008 / 0.023 rad/s (0.125 / 0.127 at 0.1 N m); "
                       "reference features within 0.01 of the 0.1 N m ones; arm leader-follower "
                       "error unchanged (mean 0.03 / 0.29 mrad). "
                       "Model velocity 0.25-1.0 rad/s all pass 9/9 pick-and-place demos; below 0.33 "
                       "the hold wanders (0.10 rad at 0.25), above it friction is left uncompensated "
                       "(0.22 rad off target at 1.0). tests/sim/test_sim.py checks the identification and "
                       "the held finger.",
    "steer": "scripts/steer.py (issue 26; the paper has no interactive tool): a level sets z = "
             "sign * (4x - 2) from x = (z + 2) / 4, sign = the orientation read_orientation gives "
             "(latents.json), and a latent it calls undetermined does not steer; z is clipped to "
             "+-3 (the grid spans +-2; nudges of 0.5 may go one step past it); reset restarts the "
             "same start (the --seed's initial conditions) with z_cmd kept; a live rollout never "
             "ends when its task is over (Lockstep end_when_over=False), only when unstable; the "
             "live wiping half-period and tau4 minimum are tasks.switch_response over the last "
             "6 s since the grasp (about three slow half-cycles), recomputed every 0.48 s; the "
             "default seed 10100 is 04_rollout's first online-switch trial, which grasps with "
             "CVAE-LSTM (Proposed); keys avoid digits 0-5 and letters, which the MuJoCo viewer "
             "binds to geom groups and rendering flags.",
    "evaluated_weights": "the paper gives Adam, lr 1e-3, clip 1.0, batch 256 and the epochs, and says "
                         "nothing on a learning-rate schedule or on which weights are evaluated; the "
                         "tables evaluated the last iterate. The last iterate is one noisy draw (its "
                         "pick-and-place TSR moves by tens of points between checkpoints 400 steps "
                         "apart), so the evaluated weights are chosen by a rule fixed, with its "
                         "candidates, before any of its pilots ran (2026-12-18): "
                         "L = the last iterate; "
                         "M = the plain mean of the last four of the ten snapshots a training saves at "
                         "every 10% of its budget (70, 80, 90, 100%; four, as in the measurement that "
                         "raised the question); "
                         "E = an exponential moving average of the weights over every step, time "
                         "constant a tenth of the budget (320 steps at the cpu budget: a rate "
                         "1/320 per step), started from the initial weights, no warm-up; "
                         "D = the paper's constant lr for the first 80% of the budget, then linearly to "
                         "zero over the last 20% (a cool-down of that length matches a cosine schedule "
                         "in Hagele et al. 2024), its last iterate evaluated. "
                         "Rule: ACT and CVAE-LSTM (the baselines, which no weak-label loss confounds) on "
                         "pick-and-place (where the last iterate's spread is largest), training seeds 0, "
                         "1 and 2, each training's weights rolled out on the 50 development starts "
                         "(rollout.DEV_SEED0, never the evaluation starts); each arm's successes are "
                         "pooled over the 6 trainings (300 rollouts); the arm with the most is chosen, "
                         "except that the simplest arm (order L < M < E < D) within 9 successes (3 "
                         "points) of it is chosen instead. The chosen arm is applied to all eight models. "
                         "The step budget is not changed by this study: the TSR-against-step curve is "
                         "reported, not used to choose. "
                         "Outcome (pilots of 2026-12-18, tables/weights_arms.md): successes pooled "
                         "over the 6 trainings, last 72/300, mean 101, ema 143, decay 128: the rule "
                         "chooses ema (the EMA is at or above the last iterate in all 6 trainings). "
                         "Applied to all eight models with the regeneration of every committed "
                         "checkpoint (EVALUATED_ARM = 'ema'): weights.pt holds the EMA, model.pt the "
                         "last iterate and the EMA's state for an exact resume. "
                         "Checked in float64 evaluation (experiments/weights_arms_f64.toml, 2026-12-20, "
                         "reading committed before its jobs): the 6 jobs retrained on another host are "
                         "machine twins (their losses differ from step 64 on), and the rule over the 12 "
                         "trainings of both sets chooses ema again (last 166/600, mean 183, ema 252, decay "
                         "229; the twins alone 94, 82, 109, 101; tables/weights_arms_f64.md).",
    "step_budget": "the paper trains for its epochs (1000 CVAE-LSTM, 5000 ACT); the cpu profile "
                   "trains 3200 steps (03_train.py CPU_STEPS), and on the EMA weights the three "
                   "training seeds' TSRs still spread by up to 30 points (tables/starts.md). Whether "
                   "a longer budget narrows that is decided by a rule fixed, with its candidates, "
                   "before any of its pilots ran (2026-12-18, 16:30 UTC; experiments/budget.toml, "
                   "scripts/budget_arms.py): "
                   "B1 = the cpu budget, 3200 steps, EMA time constant 320 steps (the committed "
                   "weights); "
                   "B2 = twice it, 6400 steps: the same constant-lr training continued from step "
                   "3200 (the trajectory does not depend on the budget: constant lr, validation "
                   "draws no random numbers), with the EMA's time constant kept at 320 steps, so "
                   "that B1 is B2's state at step 3200 and the comparison is paired seed by seed. "
                   "Rule: ACT and CVAE-LSTM on pick-and-place, training seeds 0, 1 and 2, the EMA "
                   "weights rolled out on the 50 development starts (never the evaluation starts), "
                   "successes pooled over the 6 trainings (300 rollouts). B2 is adopted only if "
                   "(a) it has at least 10 more successes than B1 (beyond the evaluated-weights "
                   "rule's 9-of-300 margin) and (b) for neither model does the range of its three "
                   "seeds' successes (max - min) grow by more than 5 (10 points); otherwise B1 "
                   "stays (ties to the cheaper). The EMA at the snapshots between (every 10% of "
                   "B2) is reported, not used to choose. Adopting B2 means retraining all eight "
                   "models and every seed at 6400 steps, and regenerating every table. "
                   "Outcome (pilots of 2026-12-18, tables/budget_arms.md): (a) met, 165 against 143 "
                   "successes of 300, all of it CVAE-LSTM's (52 against 30 of 150; ACT 113 at "
                   "both); (b) not met, ACT's seed range grew from 11 to 17 successes and "
                   "CVAE-LSTM's from 10 to 15. B1 stays: the budget is unchanged, and a longer one "
                   "does not bring the seeds together (their order changes between steps 3200 and "
                   "6400). "
                   "Second pilot, its rule fixed before its rollouts ran (2026-12-18, 17:10 UTC): "
                   "since the seeds wander over thousands of steps, longer than the EMA's window, "
                   "S = the plain mean of the last iterates at the six snapshots from step 3200 to "
                   "6400 of the same continued trainings (weight averaging along the second half of "
                   "a constant-lr run, as stochastic weight averaging does, Izmailov et al. 2018), "
                   "against B1, with the same test: S is adopted only if (a) it has at least 10 "
                   "more of the 300 development-start successes than B1 and (b) neither model's "
                   "seed range grows by more than 5. Adopting S means the 6400-step budget for "
                   "every model. Outcome: (a) not met, 151 against 143 (ACT 112, CVAE-LSTM 39 of "
                   "150); (b) met, the seed ranges 11 -> 12 and 10 -> 11 successes. B1 stays: "
                   "averaging over the second half neither raises the TSR by the margin nor "
                   "narrows the seed spread. "
                   "Third pilot, its rule fixed before its jobs ran (2026-12-18, 19:47 UTC; "
                   "experiments/demos_seeds.toml case person_batch256, scripts/demos_seeds.py): "
                   "the cpu profile trains at batch 64 where the paper gives 256 "
                   "(cpu_protocol), so the gradient noise, which at a constant lr sets how far "
                   "the iterate wanders, is 4 times the paper's in variance. P256 = the paper's "
                   "batch 256 at the same 3200 steps (4 times the samples and the compute), the "
                   "EMA weights, against B1. The compute (about 26 min an ACT training here, "
                   "more for CVAE-LSTM) limits this pilot to ACT: pick-and-place, seeds 0, 1 "
                   "and 2, the 50 development starts. P256 passes only if (a) it has at least 5 "
                   "more of ACT's 150 successes (the 10-of-300 margin, halved with the "
                   "rollouts) and (b) ACT's seed range grows by no more than 5; passing does not "
                   "adopt it alone: CVAE-LSTM is then measured the same way first, and adopting "
                   "P256 means batch 256 for every model (training 4 times as long). "
                   "Outcome (tables/demos_seeds.md): ACT 36/39/30 of 50 against "
                   "42/40/31 at batch 64, 105 against 113 of 150: (a) "
                   "not met, (b) met (seed range 11 -> 9). "
                   "B1 stays: batch 64. "
                   "At fresh seeds (experiments/noise_confirm.toml, descriptive, its reading fixed "
                   "before its jobs: within 10 successes and at least B1's 101 of 150 less 10): "
                   "P256 42/27/42, range 15, so its narrowing at seeds 0-2 does not hold; a tenth "
                   "of the lr (1e-4, beyond the paper) 9/1/1, at the floor; B1 retrained here "
                   "45/17/23. Less gradient noise does not bring ACT's seeds together. "
                   "The paper's protocol, batch 256 with dropout 0.1 (experiments/paper_protocol.toml, "
                   "descriptive, its reading fixed before its jobs: the share of 3 of six trainings "
                   "within 20 points at least 0.9, at a pooled TSR no lower than the committed six's "
                   "71.3% less 10): ACT 36/38/45/35/27/36 at seeds 0-5, 72.3% pooled, range 36 "
                   "points, share 0.65, so it does not hold either; B1 stays. The same protocol for "
                   "ACT (Proposed) (experiments/paper_protocol_proposed.toml, seeds 0-2, reading fixed "
                   "first: within 20 points at a pooled TSR no lower than the committed setting's "
                   "33.3% less 10): 30/35/42, 71.3% pooled, range 24 points, so it does not hold; "
                   "dropout alone had given 40/33/50 at the same seeds. The paper's batch for "
                   "CVAE-LSTM (case person_batch256, added before its jobs ran, descriptive, its "
                   "reading fixed first: at least the person case's 30 of 150 plus 5 AND the seeds "
                   "within 20 points): 7/10/10, 27 of 150, range 6 points, so it does not hold; "
                   "'block missed' falls (85 against 116) and 'block not placed in an area' rises "
                   "(23 against 1), as for ACT.",
    "start_splits": "two sets of 50 independent starts at neutral z (common/evaluate/rollout.py "
                    "START_SPLITS): the evaluation starts, seeds 11000-11049 (04_rollout's EVAL_SEED0 "
                    "10000 + 1000 + i), which every committed table reads and on which nothing is "
                    "chosen; and the development starts, seeds 71000-71049 (DEV_SEED0 70000 + 1000 + "
                    "i), on which every pilot and every choice is judged (scripts/weights_arms.py); "
                    "the pipeline reads them only to describe the seed spread a second time "
                    "(scripts/dev_starts.py, tables/seed_spread.md's second table), never to "
                    "choose. Both draw the start pose and object "
                    "offset from the same distribution (rollout.initial_conditions); the grid's "
                    "matched sets (10000-10007) and the chunking trials (10100-10109) are neither.",
    "claims": "'proposed higher TSR than baselines' = each proposed >= its baseline and one strictly "
              "higher; 'mostly > 1.00' = more than half of the 20 cells the paper evaluates, judged only "
              "when all 20 are evaluable (the 'verdicts' rule, no minimum share below all: a cell "
              "is missing because its rollouts failed, which is not independent of how the model "
              "responds to z, so the evaluable cells are not a fair sample of the 20); "
              "'entangled' = all six "
              "baseline CVAE-LSTM wiping MDEs >= 0.90 (the paper's text says > 1.00, its table has "
              "0.92); 'high TSR' = >= 90% (05_tables.py).",
    "act_dropout": "the paper gives no dropout for ACT; the original ACT's is 0.1 (ACT_DROPOUT), which "
                   "the paper profile keeps. The cpu and smoke profiles train ACT without dropout "
                   "(03_train.py CPU_ACT_DROPOUT = 0), on the reasoning that their few epochs cannot "
                   "overfit and that the masks cost 40% of an ACT step here. The first half of that "
                   "reasoning is contradicted by the measurements: in every training of the "
                   "step-budget pilot the validation L_rec is lowest at 20-40% of the cpu budget and "
                   "rises after it (tables/budget_arms_val.csv), and each ACT training's grasp error "
                   "is its own (averaging three trainings' chunks cut 'block missed' from 29% to 3%, "
                   "tables/ensembles.md), the signature of a fit to the training's particulars that "
                   "regularisation reduces. So the original ACT's dropout is a lever on the seed "
                   "spread within the method, tested by a rule fixed before any of its jobs ran "
                   "(2026-12-19, this commit; experiments/demos_seeds.toml case person_dropout01, "
                   "scripts/demos_seeds.py): D01 = ACT's transformer dropout 0.1 (03_train.py "
                   "--act-dropout 0.1), the cpu protocol otherwise (batch 64, 3200 steps, the EMA "
                   "weights), against B1 = dropout 0 (the committed setting, case person). ACT on "
                   "pick-and-place, training seeds 0, 1 and 2, the 50 development starts (never the "
                   "evaluation starts), by the step budget's test as P256's (metrics.lever_test, ACT "
                   "only, the gain halved with the rollouts): D01 passes only if (a) it has at least 5 "
                   "more of ACT's 150 successes and (b) ACT's seed range (max - min successes) grows "
                   "by no more than 5. Passing does not adopt it alone: ACT (Proposed) on "
                   "pick-and-place is then measured the same way first, and adopting D01 means "
                   "dropout 0.1 for both ACT models on both tasks and every seed, and regenerating "
                   "every table. Beyond the rule, reported and not used to choose: whether D01's "
                   "three seeds lie within 10 successes (20 points, the criterion the seed spread is judged by). "
                   "Outcome (2026-12-19/20, tables/demos_seeds.md): D01 passes for ACT, 43 / 44 / 49 "
                   "of 50 against 42 / 40 / 31 (136 against 113 of 150; seed range 11 -> 6, so its "
                   "seeds lie within 10). The second step, ACT (Proposed) against its committed "
                   "weights (B1, 15 / 15 / 20): 40 / 33 / 50, 123 against 50 of 150, (a) met, (b) not "
                   "met (seed range 5 -> 17). By the rule as fixed, B1 stays: dropout is not adopted, "
                   "and the tables stay at dropout 0. "
                   "Confirmation, its rule written after that outcome and fixed before any of its "
                   "jobs ran (2026-12-20; experiments/dropout_confirm.toml): the failed step rests "
                   "on a B1 trained on another machine (the committed weights; a machine twin is a "
                   "new draw, tables/seed_factors.md) and on a range that grew from 5 at 15-20 "
                   "successes. So ACT (Proposed) is measured once more on fresh training seeds 3, "
                   "4 and 5, which no study has trained, with B1 (dropout 0) and D01 (0.1) both "
                   "trained here, on pick-and-place and the 50 development starts. D01 is adopted "
                   "(for both ACT models on both tasks and every seed, with every table "
                   "regenerated) only if (a) D01 has at least 5 more of the 150 successes and (b) "
                   "its seed range grows by no more than 5 or is at most 10 successes (the "
                   "criterion's 20 points; metrics.lever_test within=10: the clause added after "
                   "seeing the range grow from a floor). Otherwise B1 stays for good. The fresh "
                   "seeds decide, not the results above. Outcome (2026-12-20, tables/demos_seeds.md, "
                   "demos_seeds_confirm.csv): B1 25 / 31 / 15, D01 47 / 41 / 14; (a) met (102 "
                   "against 71 of 150), (b) not met (seed range 16 -> 33). B1 stays for good: the "
                   "cpu profile keeps ACT without dropout. Dropout raises ACT (Proposed) on average "
                   "at all six seeds but one, and does not make its trainings agree (one of six "
                   "fails 35 of 50 starts by 'block missed'). Beyond the rule (descriptive, declared "
                   "before its jobs): ACT at the same fresh seeds, B1 46 / 20 / 35, D01 42 / 4 / 45, "
                   "so ACT's narrow dropout seeds 0-2 were a draw.",
}
