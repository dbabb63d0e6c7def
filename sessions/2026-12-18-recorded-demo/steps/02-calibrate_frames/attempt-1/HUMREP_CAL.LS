/PROG  HUMREP_CAL
/ATTR
OWNER       = MNEDITOR;
COMMENT     = "frame calibration";
PROG_SIZE   = 0;
CREATE      = DATE 26-12-18  TIME 12:14:26;
MODIFIED    = DATE 26-12-18  TIME 12:14:26;
FILE_NAME   = ;
VERSION     = 0;
LINE_COUNT  = 22;
MEMORY_SIZE = 0;
PROTECT     = READ_WRITE;
TCD:  STACK_SIZE    = 0,
      TASK_PRIORITY = 50,
      TIME_SLICE    = 0,
      BUSY_LAMP_OFF = 0,
      ABORT_REQUEST = 0,
      PAUSE_REQUEST = 0;
DEFAULT_GROUP   = 1,*,*,*,*;
CONTROL_CODE    = 00000000 00000000;
/MN
   1:  UTOOL_NUM=1 ;
   2:  UFRAME_NUM=0 ;
   3:J P[1:station 0] 30% FINE ;
   4:  WAIT 1.00(sec) ;
   5:J P[2:station 1] 30% FINE ;
   6:  WAIT 1.00(sec) ;
   7:J P[3:station 2] 30% FINE ;
   8:  WAIT 1.00(sec) ;
   9:J P[4:station 3] 30% FINE ;
  10:  WAIT 1.00(sec) ;
  11:J P[5:station 4] 30% FINE ;
  12:  WAIT 1.00(sec) ;
  13:J P[6:station 5] 30% FINE ;
  14:  WAIT 1.00(sec) ;
  15:J P[7:station 6] 30% FINE ;
  16:  WAIT 1.00(sec) ;
  17:J P[8:station 7] 30% FINE ;
  18:  WAIT 1.00(sec) ;
  19:J P[9:station 8] 30% FINE ;
  20:  WAIT 1.00(sec) ;
  21:J P[10:station 9] 30% FINE ;
  22:  WAIT 1.00(sec) ;
/POS
P[1:"station 0"]{
   GP1:
   UF : 0, UT : 1,
   J1=  -20.000000 deg,   J2=   10.000000 deg,   J3=  -30.000000 deg,
   J4=    0.000000 deg,   J5=   30.000000 deg,   J6=  -40.000000 deg
};
P[2:"station 1"]{
   GP1:
   UF : 0, UT : 1,
   J1=  -20.000000 deg,   J2=   10.000000 deg,   J3=  -30.000000 deg,
   J4=    0.000000 deg,   J5=   65.000000 deg,   J6=  -40.000000 deg
};
P[3:"station 2"]{
   GP1:
   UF : 0, UT : 1,
   J1=  -20.000000 deg,   J2=   25.000000 deg,   J3=  -35.000000 deg,
   J4=    0.000000 deg,   J5=   35.000000 deg,   J6= -120.000000 deg
};
P[4:"station 3"]{
   GP1:
   UF : 0, UT : 1,
   J1=   20.000000 deg,   J2=   10.000000 deg,   J3=  -30.000000 deg,
   J4=    0.000000 deg,   J5=   65.000000 deg,   J6= -120.000000 deg
};
P[5:"station 4"]{
   GP1:
   UF : 0, UT : 1,
   J1=   20.000000 deg,   J2=   25.000000 deg,   J3=  -35.000000 deg,
   J4=    0.000000 deg,   J5=   35.000000 deg,   J6=  -40.000000 deg
};
P[6:"station 5"]{
   GP1:
   UF : 0, UT : 1,
   J1=   20.000000 deg,   J2=   25.000000 deg,   J3=  -35.000000 deg,
   J4=    0.000000 deg,   J5=   35.000000 deg,   J6=   40.000000 deg
};
P[7:"station 6"]{
   GP1:
   UF : 0, UT : 1,
   J1=   20.000000 deg,   J2=   25.000000 deg,   J3=  -35.000000 deg,
   J4=    0.000000 deg,   J5=   35.000000 deg,   J6=  120.000000 deg
};
P[8:"station 7"]{
   GP1:
   UF : 0, UT : 1,
   J1=   20.000000 deg,   J2=    0.000000 deg,   J3=  -35.000000 deg,
   J4=    0.000000 deg,   J5=   70.000000 deg,   J6=  120.000000 deg
};
P[9:"station 8"]{
   GP1:
   UF : 0, UT : 1,
   J1=  -20.000000 deg,   J2=   25.000000 deg,   J3=  -35.000000 deg,
   J4=    0.000000 deg,   J5=   35.000000 deg,   J6=  120.000000 deg
};
P[10:"station 9"]{
   GP1:
   UF : 0, UT : 1,
   J1=  -20.000000 deg,   J2=    0.000000 deg,   J3=  -35.000000 deg,
   J4=    0.000000 deg,   J5=   70.000000 deg,   J6=  120.000000 deg
};
/END
