"""Outputs: trajectory log, metrics, video, manifest. They read logged arrays only."""
