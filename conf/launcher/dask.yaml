# Seeds as futures on an existing Dask distributed cluster: start a scheduler
# and workers (docs/usage/cluster.md), then
#   pogo run launcher=dask launcher.address=tcp://HOST:8786
# The parent process stays the only database writer; n_jobs is not used (the
# cluster's workers are). Each seed is one task; a seed whose task kills its
# worker again and again (Dask's KilledWorker) is reported and the others land.
name: dask
address: null            # tcp://HOST:PORT of the scheduler; required
connect_timeout_s: 30    # s to wait for the scheduler before giving up
