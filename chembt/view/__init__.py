"""Looking at a run in 3-D: what the record keeps for it (:mod:`chembt.view.state`, always
used), and the viser server (:mod:`chembt.view.server`, imported only by ``chembt run
--view`` and ``chembt view``: viser is needed there only)."""
