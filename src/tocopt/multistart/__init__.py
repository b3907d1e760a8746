"""Several starts of one problem: the initial guesses, and the pool that runs them inline or
in processes of their own."""
