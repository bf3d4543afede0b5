"""Monte Carlo campaigns: a spec of scenarios, controllers and varied parameters, flown on Dask
with results in Parquet (spec, engine, flights, batched Diagrams, results, report)."""
