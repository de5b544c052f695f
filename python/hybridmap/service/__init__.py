"""The localization service: `hybridmap serve --maps maps/` (see cli.py).

registry.py loads every scene's published `maps/{scene}/current` and follows
the nightly publish (background reload, atomic switch); app.py is the HTTP
API and the web page (static/); metrics.py the Prometheus metrics.
"""
