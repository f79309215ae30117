"""The scenes shipped with mi_shadeedit (installed as the package data mi_shadeedit.scenes)."""
