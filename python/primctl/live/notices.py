"""What the demonstrator is told while moving, as text: the console (live/controller.py) and the live view
(view/live.py) say it alike."""


def recognizing_text(m) -> str:
    """'recognizing 4 (0.97)': a recognition_event_t (the primitive recognized in the motion going on)."""
    return f"recognizing {m.node} ({m.probability:.2f})"


def next_text(m) -> str:
    """'next: 5 (0.62), 2 (0.20)': a prediction_event_t (the primitives most likely to follow), most likely first."""
    return "next: " + ", ".join(f"{node} ({p:.2f})" for node, p in zip(m.next_nodes, m.probabilities))
