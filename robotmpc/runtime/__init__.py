"""Plumbing any stage may use: atomic files, the console, executors and the task store.

Holds files written whole or not at all (`files`), progress bars and tables
(`console`, with the one-line argument `Parser`), the local process pool and
Dask executors (`executors`) and the resumable per-task records
(`taskstore`). Nothing here knows about arms or controllers.

May import: nothing of robotmpc but `robotmpc._version`.
"""
