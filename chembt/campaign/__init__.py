"""Campaigns: a grid of ``chembt run`` runs on Ray, resumable, with their results, fits and plots.

``chembt campaign CAMPAIGN.yaml`` (chembt.cli.campaign) is the front door; :mod:`.spec` reads
the YAML, :mod:`.engine` runs jobs on Ray (every evaluation in tools/ uses it too),
:mod:`.runs` is one run on a worker, :mod:`.store` the results folder, :mod:`.driver` ties
them together, :mod:`.fit` and :mod:`.report` make the curves and plots, :mod:`.faultrun`
is a run with a device fault injected over serial.
"""
