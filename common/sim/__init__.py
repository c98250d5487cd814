"""The simulator: robot and scenes, bilateral controller, the scripted operator, tasks' checks, rendering."""
