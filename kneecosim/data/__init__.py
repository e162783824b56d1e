"""Package data of kneecosim: ``kneecosim.data.scenarios`` and ``kneecosim.data.sweeps``.

They are the repository's ``scenarios/`` and ``sweeps/`` folders (mapped in pyproject.toml), found
through importlib.resources by ``kneecosim.resources``. ``uci_lower_limb/`` holds an excerpt of the
public UCI "EMG dataset in Lower Limb" (its README names the authors, the licence and the changes).
"""
