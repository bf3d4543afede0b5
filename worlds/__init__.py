"""Bundled data, installed as the package drake_quad.worlds: world files (.yaml, .txt, .json)
and scenario files (.yaml). Read through drake_quad.resources; `drake-quad worlds` lists them."""
