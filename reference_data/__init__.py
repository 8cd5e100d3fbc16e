"""Shipped reference data, installed as the package ``suites.reference_data`` (pyproject.toml maps this folder there).

Each ``.npz`` has an entry in MANIFEST.json: its sha256 (checked on every load, suites/base.py), the generator
that made it (the ``generate_*.py`` scripts here, run from a checkout), the method, its estimated accuracy and
the parameters it was made for.
"""
