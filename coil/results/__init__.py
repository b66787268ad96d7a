"""Results of finished runs, for people: learning-curve and body plots, marker videos."""
