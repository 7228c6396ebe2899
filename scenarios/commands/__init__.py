"""Subcommands of ``graspe``: each module here defines ``register(sub, bench)``.

``sub`` is the top-level subparsers object and ``bench`` the subparsers of ``graspe bench``; a module
adds its parsers and sets ``func`` on each to a handler ``(args) -> int``. Modules are discovered in
name order, so a new command is a new file here.
"""
