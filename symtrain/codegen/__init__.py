"""Compile stage: CasADi Functions (+ the hand-written loop) -> generated C -> a verified,
content-addressed shared library (:mod:`.cache`), the time loop over it (:mod:`.kernel`)
and standalone bundles (:mod:`.export`).

Knows no train and no YAML: may import :mod:`symtrain.core` only.
"""
