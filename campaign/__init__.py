"""Campaign manifests and the batch runner (ingest → pose → train → evaluate → compensate → report)."""
