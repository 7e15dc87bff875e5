"""models: the HMPO CNN+LSTM predictor (section 4.1), its 8 input variants, the tracking +
EKF and extrapolation baselines, training and 5-fold evaluation (section 6.1).

Entry points: ``hmpo.models.subcommands.train_main`` / ``eval_main`` (``hmpo train`` / ``hmpo eval``),
``hmpo.models.train.train_run``, ``hmpo.models.evaluate.evaluate``, ``hmpo.models.network.HMPONet``,
``hmpo.models.baselines.predict_baseline``. See models/README.md and docs/architecture.md.
"""
