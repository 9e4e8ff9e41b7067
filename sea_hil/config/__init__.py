"""Configuration: the model (:mod:`.model`, pure), its field machinery (:mod:`.schema`), reading
YAML (:mod:`.loading`) and scenarios (:mod:`.scenario`).  Import from those modules: this
package's ``__init__`` stays empty so the pure modules never pull in the file readers.
"""
