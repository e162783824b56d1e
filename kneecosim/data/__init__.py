"""Package data of kneecosim: ``kneecosim.data.scenarios`` and ``kneecosim.data.sweeps``.

They are the repository's ``scenarios/`` and ``sweeps/`` folders (mapped in pyproject.toml), found
through importlib.resources by ``kneecosim.resources``.
"""
