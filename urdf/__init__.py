"""Bundled URDFs, installed as the package data ``fixedtime_robot._urdf``."""
