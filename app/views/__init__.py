"""One module per view; each builds its Panel object and an ``update`` for new results."""
