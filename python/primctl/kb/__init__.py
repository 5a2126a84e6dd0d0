"""The knowledge base: its store (SQLite), what describes it (view, reports), and what is generated from it."""
