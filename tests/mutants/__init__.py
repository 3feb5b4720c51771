"""Curated mutation testing (`make mutate`): the list, its validation and the runner."""
