"""Sweeps on Dask: the design (:mod:`~optnav.sweep.design`), running it (:mod:`~optnav.sweep.engine`),
its results table (:mod:`~optnav.sweep.table`) and what comes out of it (:mod:`~optnav.sweep.report`),
as do-mpc's sampling separates them."""
