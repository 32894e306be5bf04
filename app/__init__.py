"""microdisk web explorer: Panel + Bokeh (+ PyVista) front end of the :mod:`solver` package."""
