"""What every layer of depth_design uses: errors, declared constraints, parameter fields, files.

* :mod:`.errors` — :class:`ConfigError` and the other exceptions the toolkit raises;
* :mod:`.validation` — constraints declared as data, and the :func:`~.validation.checked`
  decorator that applies them to a function's arguments;
* :mod:`.params` — :func:`~.params.param`, the dataclass field every parameter section uses;
* :mod:`.files` — atomic writes and staged output folders;
* :mod:`.html` — the small HTML tables result objects show in a notebook;
* :mod:`.compiled` — the mark on functions the batch engine compiles, and ``clip``;
* :mod:`.lazy` — the ``__getattr__`` of a package whose re-exported names are imported
  on first use;
* :mod:`.version` — the package version.

Nothing here imports from another part of depth_design.
"""
