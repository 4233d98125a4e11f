"""The test suite (a package, so that fixture modules load as pytest plugins)."""
