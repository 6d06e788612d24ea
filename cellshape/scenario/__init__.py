"""Layer 8, scenario files: YAML read safely (`yamlfile`), the schema and its loader
(`schema`), whole-scenario channel rules (`channel`), key paths (`keypath`), resource
limits (`limits`) and the shipped scenarios (`shipped`).
"""
