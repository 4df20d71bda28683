"""The browser user study: server, study flow, game loop, storage, export, bots and benchmarks."""
