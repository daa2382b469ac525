"""One module per study: reads a campaign's records, writes its results/ folder."""
