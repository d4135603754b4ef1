"""Application layer: the whole pipeline from a configuration file, and the CLI.

* :mod:`.config` — the TOML run configuration, validated before any compute;
* :mod:`.pipeline` — :func:`~.pipeline.run_pipeline`, files to uncertain model;
* :mod:`.executors` — the ``[compute]`` table as a :class:`concurrent.futures.Executor`;
* :mod:`.cli` — the ``ctrl-uncertain`` command.

It imports the stages; no stage imports it. Its modules are imported on demand
(this ``__init__`` imports nothing), so ``import ctrl_uncertain`` stays light.
"""
