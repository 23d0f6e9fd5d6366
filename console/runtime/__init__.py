"""The backend control thread and the snapshot a UI reads from it."""
