"""Playing games: batched rollouts of an agent with a partner, fluency measures, the overcooked-ai check."""
