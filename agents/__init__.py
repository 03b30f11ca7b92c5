"""What a robot or an item is and decides: the FSM, the items' states, the paper's forces."""
