"""The per-pair products a run can write (``--products``), and which a finished run wrote.

In ``io`` (below every stage) so that the stages that read a run (models, export, report,
the API) can check for what they need without importing the pipeline; the writer is
:mod:`motionstereo.pipeline.writer`.
"""

from __future__ import annotations

import json
from collections.abc import Iterable
from pathlib import Path

from motionstereo.errors import InputError

#: the per-pair products a run can write, in the order ``--products`` lists them
PRODUCTS = ("heights", "depth", "confidence", "colour", "foreground", "validity", "clouds")
#: each product's files, ``(folder, extension)``
PRODUCT_FILES: dict[str, tuple[tuple[str, str], ...]] = {
    "heights": (("height_mm", ".npy"), ("height_mm", ".png")),
    "depth": (("depth_mm", ".npy"), ("depth_mm", ".png")),
    "confidence": (("confidence", ".png"),),
    "colour": (("colour", ".png"),),
    "foreground": (("foreground", ".png"),),
    "validity": (("validity", ".png"),),
    "clouds": (("clouds", ".ply"),),
}
#: what the models stage reads of each pair (validity when there is one)
MODELS_NEED = ("heights", "foreground", "colour", "confidence")


def resolve_products(products: str | Iterable[str] | None, clouds: str = "all"
                     ) -> tuple[str, ...]:
    """The products a run writes, in :data:`PRODUCTS` order.

    Args:
        products: comma-separated names or a list of them (``"all"``: every one; None:
            every one).
        clouds: the cloud mode (``"none"`` takes ``clouds`` out).

    Raises:
        InputError: an unknown or repeated name, none at all, or ``clouds="objects"`` with
            ``clouds`` left out of ``products``.
    """
    if products is None:
        names = list(PRODUCTS)
    else:
        items = products.split(",") if isinstance(products, str) else list(products)
        names = [str(n).strip() for n in items if str(n).strip()]
        if names == ["all"]:
            names = list(PRODUCTS)
        unknown = [n for n in names if n not in PRODUCTS]
        if unknown:
            raise InputError(f"unknown product(s) {', '.join(map(repr, unknown))} in "
                             f"--products; the products are {','.join(PRODUCTS)}")
        if len(set(names)) != len(names):
            raise InputError(f"--products names a product twice: {','.join(names)}")
        if not names:
            raise InputError(f"--products names no product; the products are "
                             f"{','.join(PRODUCTS)}")
        if clouds == "objects" and "clouds" not in names:
            raise InputError("--clouds objects contradicts --products without clouds")
    if clouds == "none":
        names = [n for n in names if n != "clouds"]
    return tuple(n for n in PRODUCTS if n in names)


def products_written(out: str | Path) -> tuple[str, ...]:
    """The per-pair products a finished run wrote (``summary.json``'s ``products``; a run
    made before the list was recorded wrote all but the clouds ``--clouds none`` left out).

    Raises:
        InputError: no readable ``summary.json``.
    """
    path = Path(out) / "summary.json"
    try:
        summary = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise InputError(f"unreadable run summary: {exc}", path) from None
    listed = summary.get("products")
    if isinstance(listed, list):
        return tuple(str(p) for p in listed)
    mode = (summary.get("clouds") or {}).get("mode", "all")
    return tuple(p for p in PRODUCTS if p != "clouds" or mode != "none")


def require_products(out: str | Path, needed: Iterable[str], *, stage: str,
                     written: Iterable[str] | None = None, hint: str = "") -> None:
    """Raise the one-line error of a stage that needs products a run does not write.

    Args:
        out: the run folder.
        needed: the products the stage reads.
        stage: the stage, in words (``"the models stage"``).
        written: the run's products (default: :func:`products_written` of ``out``).
        hint: another way out, appended to the message (``" or ..."``).

    Raises:
        InputError: a needed product is missing; the message names it and ``--products``.
    """
    have = tuple(products_written(out) if written is None else written)
    missing = [p for p in needed if p not in have]
    if missing:
        raise InputError(f"{stage} needs the product(s) {','.join(missing)}, which "
                         f"--products {','.join(have)} leaves out: add them to --products"
                         f"{hint}", out)
