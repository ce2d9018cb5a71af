"""The detectors' scoreboard (`dpa detect-eval`): the detectors on streams with known switches.

Modules: `streams` (the seeded batch streams and their actors), `ground_truth` (true flips from the
sim's own flags), `scoring` (events against the truth), `evaluate` (ScoreboardConfig -> one
result dict, and its table).

Streams (MuJoCo, no ROS; seeded, so the same seed gives the same numbers):
* `random`: N cheetahs under uniform random actions, starting on `vanilla` and switching
  vanilla -> bigleg -> vanilla ... every `switch_every` env-steps, `switches` times (the sim's
  own switch: every episode is cut and every env reset);
* `policy` (with `--anchors DIR`): the same, acted by the best anchor of that store (highest
  score), sampling from its Gaussian with its own observation normaliser, as the learner acts;
* `learning` (with `--learning`): the same switches, acted by a PPO learner (the built-in
  defaults of config/learner.yaml: DPA with lambda 1, oracle task labels) that trains from
  scratch on the stream it acts in, so the detectors face a policy that keeps changing, from
  random-like at the start to running well (slow: PPO updates every 2048 env-steps);
* `flip`: gentle random actions (x `GENTLE_ACTIONS`: no cheetah flips by itself) on
  `vanilla`, where at seeded random times (about every `FLIP_EVERY` steps per env) an env is
  turned onto its back and, `FLIP_HOLD` steps later, set upright again: flips and
  recoveries at known times. Only the flip detector sees it: turning a body over by hand
  is no task change.

Every task-change detector sees the same batches of the switch streams in one pass; the
flip detector sees every stream.

Task changes. The switch at env-step T is the batch stepped with the switch (its `obs` are
the new body's, so the first new transition ends at T + N). A switch is *detected* when a
detector's first event after T comes no later than min(T + max_delay, next switch); the
delay is that event's env-step minus T. Every other event (before the first switch, a
second one after a switch, one past the window) is a false alarm. Reported: recall,
false alarms per 1M env-steps (of the switch streams), median and max delay (env-steps),
and `labels`: the most task labels a detector used in one stream (2: it told the bodies
apart and recognised each return; more: false alarms or returns taken for new tasks).

Flips, two ground truths, both fixed whatever the flip detector's settings:
* scripted (the `flip` stream; the JSON's "flip"): a true flip is a scripted one that lasted
  at least `TRUTH_MIN_STEPS` steps; shorter ones are too brief to call either way, and an
  event near one is not judged. A true flip ended by the script expects a recovery.
* natural (the switch streams; "flip_natural"; random actions flip vanilla cheetahs often):
  a true flip is a run of at least `TRUTH_MIN_STEPS` steps of one episode with the torso
  upside down (|pitch| > pi/2) during which head or torso touched the floor; it expects a
  recovery when it ends with the torso coming up rather than with the episode.
A FLIP event matches the true flip of its env that spans its step, with `TOLERANCE` steps of
slack either side (only the first match counts; any other FLIP event is false); a RECOVERY
matches the end of a true flip within `TOLERANCE` steps (+ `recover_steps`).
precision = matching events / judged events, recall = true flips matched / true flips.
"""
