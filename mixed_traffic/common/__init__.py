"""What every layer may use: the ego's action encoding (:mod:`.actions`), atomic files and
folder locks (:mod:`.fileio`), small numeric helpers (:mod:`.numeric`), provenance (commit,
lock, machine: :mod:`.provenance`) and the pool that runs jobs in processes or on Ray
(:mod:`.jobs`). It imports nothing else of the package."""
