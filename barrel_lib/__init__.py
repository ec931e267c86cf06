"""BARReL replication library, in layers that import only downward:

``core`` (paths, provenance, machine, the paper's numbers, the registry) < ``method`` (envs, models, attacks,
recovery, decide, metrics, evaluation) < ``training`` < ``analysis`` < ``report``; the commands
``python -m barrel_lib.train``, ``python -m barrel_lib.grid`` and ``python -m barrel_lib.book`` on top.
"""

__version__ = "0.1.0"
