"""Package data: an excerpt of the public UCI "EMG dataset in Lower Limb".

See uci_lower_limb/README.md (authors, licence, what was changed).
"""
