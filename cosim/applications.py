"""Applications on top of the engine, found through the ``cosim.applications`` entry points
(pyproject.toml). Importing an application registers its Python blocks, its analyses and its
commands; the engine itself names none of them."""

from __future__ import annotations

from importlib import metadata

GROUP = "cosim.applications"
_loaded: dict[str, object] | None = None


def load_applications() -> dict[str, object]:
    """Import every installed application once; returns name -> module."""
    global _loaded
    if _loaded is None:
        _loaded = {}
        for entry in sorted(metadata.entry_points(group=GROUP), key=lambda e: e.name):
            _loaded[entry.name] = entry.load()
    return _loaded


class Registry(dict):
    """Name -> class of one kind of plug-in (Python blocks, analyses); `register` is the class
    decorator, `find` looks a name up after loading the installed applications."""

    def __init__(self, attribute: str):
        super().__init__()
        self.attribute = attribute  # the class attribute that gets the registered name

    def register(self, name: str):
        def decorate(cls):
            setattr(cls, self.attribute, name)
            self[name] = cls
            return cls

        return decorate

    def find(self, name) -> tuple[type | None, dict]:
        """(the class registered as `name` or None, every registered one)."""
        if not isinstance(name, str):
            return None, self
        if name not in self:
            load_applications()
        return self.get(name), self
