"""The studies behind the docs' figures and tables that need ``agents/`` (the baselines, the passive twin):
``python -m agents.studies NAME [options]`` (``--help`` lists them; ``python -m agents.studies NAME --help``
their options).  They live here, not in :mod:`ttb_env.studies` (``ttb study``), because ``ttb_env`` never
imports ``agents``.  Every study is a module with ``main(argv, prog) -> int``.
"""

#: name -> (module, what it makes)
STUDIES = {
    "learning-signal": ("agents.studies.learning_signal",
                        "the advantage of a deviation from passive against the noise of the returns, by branching "
                        "(docs/training.md)"),
    "reward-baseline-noise": ("agents.studies.reward_baseline_noise",
                              "the noise of the returns with and without a passive twin (docs/training.md)"),
    "skyhook-landscape": ("agents.studies.skyhook_landscape",
                          "skyhook's validation a_w over a grid of its own gains (docs/training.md)"),
}
