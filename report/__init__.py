"""Presentation: plotly figures, markdown tables and offline HTML pages, from numpy arrays and plain records.

Pure: no zarr, no params, no CLI (stages and commands gather the data and write the files). `figures`
(evaluation and training), `diagnose_figures` (a diagnosis), `tables` (the evaluate stage's markdown), `html`
(pages that embed plotly.js once and reference no external URL, with a tiny markdown converter).
"""
