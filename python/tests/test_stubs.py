"""The type stub of the compiled module: installed with the package (the wheel carries it and
`py.typed`), and naming what the module has (module names, class members, parameters)."""

import ast
import inspect
from pathlib import Path

import ductbench
from ductbench import _ductbench


def test_type_stub_is_installed_and_matches_the_module():
    pkg = Path(ductbench.__file__).parent
    assert "site-packages" in pkg.parts  # the installed package, not python/ductbench
    stub = pkg / "_ductbench.pyi"
    assert stub.is_file() and (pkg / "py.typed").is_file()
    tree = ast.parse(stub.read_text())
    names, classes = set(), {}
    for node in tree.body:
        if isinstance(node, ast.AnnAssign):
            names.add(node.target.id)
        elif isinstance(node, ast.ClassDef):
            names.add(node.name)
            classes[node.name] = {
                f.name: [a.arg for a in f.args.args[1:]]
                for f in node.body
                if isinstance(f, ast.FunctionDef)
            }
    public = {n for n in dir(_ductbench) if not n.startswith("_")}
    assert names == public
    for cname, methods in classes.items():
        cls = getattr(_ductbench, cname)
        members = {n for n in dir(cls) if not n.startswith("_")}
        assert set(methods) - {"__new__"} == members, cname
        assert list(inspect.signature(cls).parameters) == methods["__new__"], cname
        for m, params in methods.items():
            attr = getattr(cls, m)
            if m == "__new__" or isinstance(attr, property) or not callable(attr):
                continue
            got = [p for p in inspect.signature(attr).parameters if p != "self"]
            assert got == params, f"{cname}.{m}"
