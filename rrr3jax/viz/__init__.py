"""Viz layer: figures of a result (`plotting`) and of studies (`studies`: sweep heatmaps,
tuning histories), animations (`animation`) and the one-page report of a result
(`report`). Nothing here chooses a Matplotlib backend; the command line does."""
