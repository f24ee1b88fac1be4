"""Test profiles and station files: the one boundary where YAML and --set become validated objects, and the
references as arrays.
"""
