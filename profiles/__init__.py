"""The shipped test profiles, suites, studies, campaigns and station files, installed as package data of
``rig.profiles``: ``rig list`` shows them and every command takes one by name (``rig run paper/sine_025hz``) as
well as by path. Nothing here is code; :mod:`rig.profile.catalog` finds the files."""
