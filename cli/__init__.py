"""The ``qft`` command line (installed as the import package ``qft_cli``)."""
