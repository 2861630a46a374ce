"""Viz layer: figures (`plotting`), animations (`animation`) and the one-page report of a
result (`report`). Nothing here chooses a Matplotlib backend; the command line does."""
