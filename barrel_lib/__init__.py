"""BARReL replication library: models, environments, attack, recovery, metrics, training, checkpoints."""

__version__ = "0.1.0"
