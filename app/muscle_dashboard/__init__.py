"""The muscle-core dashboard (served by ``panel serve app``).

Kept import-free: the PNG worker process imports :mod:`.export` without Panel.
"""
