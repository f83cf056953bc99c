int msol_core_placeholder = 0;
