"""Every public function, class and method documents every parameter (numpydoc)."""

import importlib
import inspect
import pkgutil

import pytest
from numpydoc.docscrape import ClassDoc, FunctionDoc

import ctrl_uncertain

SKIP_MODULES = {"ctrl_uncertain.app.cli"}


def _public_objects():
    seen = set()
    for info in pkgutil.walk_packages(ctrl_uncertain.__path__, "ctrl_uncertain."):
        if info.name in SKIP_MODULES or info.name.rsplit(".", 1)[-1].startswith("_"):
            continue
        module = importlib.import_module(info.name)
        for name in getattr(module, "__all__", []):
            obj = getattr(module, name)
            if not (inspect.isfunction(obj) or inspect.isclass(obj)):
                continue
            if getattr(obj, "__module__", "") != module.__name__ or id(obj) in seen:
                continue
            seen.add(id(obj))
            yield f"{module.__name__}.{name}", obj
            if inspect.isclass(obj):
                for meth_name, meth in vars(obj).items():
                    if meth_name.startswith("_"):
                        continue
                    func = meth.__func__ if isinstance(meth, (classmethod, staticmethod)) else meth
                    if inspect.isfunction(func):
                        yield f"{module.__name__}.{name}.{meth_name}", func


def _documented(doc_params):
    names = set()
    for param in doc_params:
        for part in param.name.split(","):
            names.add(part.strip().lstrip("*"))
    return names


def _signature_params(func, skip_first):
    try:
        sig = inspect.signature(func)
    except (TypeError, ValueError):
        return []
    params = list(sig.parameters.values())
    if skip_first and params:
        params = params[1:]
    return [p.name for p in params]


OBJECTS = sorted(_public_objects(), key=lambda item: item[0])


@pytest.mark.parametrize(("qualname", "obj"), OBJECTS, ids=[q for q, _ in OBJECTS])
def test_parameters_documented(qualname, obj):
    if inspect.isclass(obj):
        doc = ClassDoc(obj, config={"show_class_members": False})
        params = _signature_params(obj.__init__, skip_first=True)
        if obj.__init__ is object.__init__:
            params = []
        # dataclass fields and __init__ parameters live in the class docstring
    else:
        doc = FunctionDoc(obj)
        is_method = "." in obj.__qualname__
        params = _signature_params(obj, skip_first=is_method)
    assert (obj.__doc__ or "").strip(), f"{qualname} has no docstring"
    missing = [p for p in params if p not in _documented(doc["Parameters"])]
    missing = [p for p in missing if p not in ("args", "kwargs")]
    assert not missing, f"{qualname}: parameters not documented: {missing}"


def test_found_the_public_api():
    names = {q.rsplit(".", 1)[-1] for q, _ in OBJECTS}
    assert {"FRFBatch", "dual_stage_hdd", "plot_batch"} <= names
