"""Everything a plant installation needs around the model: CLI, web service, database, settings."""
